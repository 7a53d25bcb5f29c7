"""Running the study: assignment to groups, balance, and (next) the session runner."""
