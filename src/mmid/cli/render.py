"""The `mmid render` command (interim: still registered by the stage itself)."""

from mmid.render import add_cli  # noqa: F401
