"""A cell's identities: its certificate authority, certificates, passwords and ACL on disk.

:mod:`controller.security.keys` writes a key directory (``cell keys init``); the bus side
(:mod:`bus.acl`, :mod:`bus.session`) reads it to open mutual-TLS sessions with the ACL applied.
"""
