"""The plugin host: discovery through the ``nkauto`` entry-point group, the checks a plugin
must pass, and one registry of named factories per role."""
from .host import PluginHost, create_host
from .registry import Entry, PartRefused, Registry

__all__ = ["Entry", "PartRefused", "PluginHost", "Registry", "create_host"]
