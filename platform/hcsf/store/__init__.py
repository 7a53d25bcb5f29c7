"""The study database: engine, models, migrations, writers, queries and export."""
