"""The lesson agent: serves the lesson in force on the bus (``lesson``)."""
