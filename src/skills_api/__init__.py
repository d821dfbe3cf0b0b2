"""skills_api."""
