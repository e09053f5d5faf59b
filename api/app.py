"""The FastAPI application: REST API under /api/v1 and the dashboard at /."""

from __future__ import annotations

from pathlib import Path

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse
from fastapi.staticfiles import StaticFiles
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from api.routes import artifacts, batches, dataset, health, motions, stats
from services.container import Services

DASHBOARD_DIR = Path(__file__).parent / "dashboard"


class BodyLimit:
    """Refuse request bodies over `limit` bytes with 413, whether or not they announce their length."""

    def __init__(self, app: ASGIApp, limit: int):
        self.app, self.limit = app, limit

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        declared = dict(scope.get("headers") or []).get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > self.limit:
            await self._too_large(send)
            return
        seen = 0

        async def limited() -> Message:
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > self.limit:
                    raise _TooLarge
            return message

        try:
            await self.app(scope, limited, send)
        except _TooLarge:
            await self._too_large(send)

    async def _too_large(self, send: Send) -> None:
        body = f'{{"detail":"request body over {self.limit} bytes"}}'.encode()
        await send(
            {
                "type": "http.response.start",
                "status": 413,
                "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())],
            }
        )
        await send({"type": "http.response.body", "body": body})


class _TooLarge(Exception):
    pass


async def validation_error(request: Request, exc: RequestValidationError) -> JSONResponse:
    """422 naming each problem's path (``settings.stages.tracking.iteratoins``), never echoing the input:
    a refused body may hold a secret."""
    detail = []
    for error in exc.errors():
        loc = [str(part) for part in error.get("loc", ())]
        where = loc[1:] if loc and loc[0] in ("body", "query", "path", "header") else loc
        message = "unknown setting" if error.get("type") == "extra_forbidden" else str(error.get("msg", "invalid"))
        detail.append({"loc": loc, "path": ".".join(where), "msg": message, "type": error.get("type", "")})
    return JSONResponse({"detail": detail}, status_code=422)


def create_app(services: Services) -> FastAPI:
    app = FastAPI(
        title="unimo",
        version="0.1.0",
        description="Control plane of the unimo data engine: submit prompt batches, follow every motion "
        "through generation, extraction and the gates, download artifacts and the dataset.",
    )
    app.state.services = services
    app.add_exception_handler(RequestValidationError, validation_error)  # type: ignore[arg-type]
    for router in (batches.router, motions.router, artifacts.router, stats.router, dataset.router, health.router):
        app.include_router(router, prefix="/api/v1")
    app.mount("/static", StaticFiles(directory=DASHBOARD_DIR / "static"), name="static")

    @app.get("/", include_in_schema=False)
    def dashboard() -> FileResponse:
        return FileResponse(DASHBOARD_DIR / "index.html")

    app.add_middleware(BodyLimit, limit=services.settings.max_request_bytes)
    return app
