"""The archive viewer: the job table, a job's details and their editor, the replay, the plots and the exports panel."""
