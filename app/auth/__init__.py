"""Who is calling: accounts, passwords, API keys, login sessions (cookie + CSRF token) and the role every route declares."""
