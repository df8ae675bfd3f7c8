"""Credentials and access control for a secured bus: a certificate
authority and one certificate per process (:mod:`~swarm.deploy.certs`), the
access-control list that lets each process speak only for itself
(:mod:`~swarm.deploy.acl`), and the Zenoh settings that carry both
(:mod:`~swarm.deploy.tls`). Used by ``swarm run --secure`` and by the lab
kit ``swarm deploy certs|acl`` (deploy/README.md)."""
