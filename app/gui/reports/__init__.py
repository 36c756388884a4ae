"""Printed and dialog-driven QC records: the PDF job report and daily summary, their map and temperature pages, and the georeference and stationing dialogs."""
