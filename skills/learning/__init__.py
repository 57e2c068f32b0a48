"""Learned exception strategies: DMPs, their generalisation, and the store."""
