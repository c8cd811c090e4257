"""The static gallery page (``page``) and its web files (``web/``)."""
