"""Offline experiment runner, summaries and plots (thesis chapter 6)."""
