"""The tracking form: the live or recorded run (worker, job set-up from the form's inputs), its settings panel and job details."""
