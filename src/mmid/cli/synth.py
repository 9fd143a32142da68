"""The `mmid synth` command (interim: still registered by the stage itself)."""

from mmid.synth import add_cli  # noqa: F401
