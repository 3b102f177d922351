"""Fleet coordinator: robots taught different concepts exchange them, then all are tested."""
