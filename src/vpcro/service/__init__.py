"""The routing service (the framework's "cloud" part): an HTTP API and a web map over one
loaded network. Needs the ``serve`` extra (FastAPI, uvicorn, shapely)."""

from .app import ServiceConfig, app_from_env, create_app
from .engine import RoutingEngine, ServiceError

__all__ = ["RoutingEngine", "ServiceConfig", "ServiceError", "app_from_env", "create_app"]
