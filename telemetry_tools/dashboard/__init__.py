"""The Dash ground-station dashboard (an adapter at the edge: needs the ``dashboard``
extra). Pure figure builders in :mod:`.figures`, the app in :mod:`.app`."""

from .app import build_app, render, serve_dashboard

__all__ = ["build_app", "render", "serve_dashboard"]
