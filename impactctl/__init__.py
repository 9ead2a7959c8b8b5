"""impactctl: plan and execute impact-driven logistics tasks for Franka Panda arms."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("impactctl")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"
