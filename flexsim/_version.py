"""The package version (a leaf module, so that writers of logs need not import the API)."""

__version__ = "0.1.0"
