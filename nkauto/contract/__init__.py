"""The plugin contract, defined once: hook specifications, the role Protocols, the factory
argument, the fault base, the blackboard keys and the API version.

Plugins do not import this package: they import :mod:`nkauto.api`, which re-exports it with the
data types and helpers a plugin needs. The core imports it directly (it depends only on the
foundations), so that ``nkauto.api`` can import the core without circles.
"""
