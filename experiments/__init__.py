"""Paper experiments on the public APIs: dataset campaigns and seed 002's report.

Nothing in the runtime imports this package; it drives cells through ``controller``'s public
API, as a user's own experiment script would.
"""
