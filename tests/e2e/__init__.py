"""Browser tests: the real server and headless Chromium."""
