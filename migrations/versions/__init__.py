"""The revisions, one file each, oldest first by their number (Alembic skips this file)."""
