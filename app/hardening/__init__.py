"""Protections in every mode, with or without accounts: Host and Origin checks, security headers, body limits, rate limits, quotas."""
