"""The FastAPI application: REST API under /api/v1 and the dashboard at /."""

from __future__ import annotations

from pathlib import Path

import structlog
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse
from fastapi.staticfiles import StaticFiles
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from api.routes import artifacts, batches, dataset, health, motions, stats, uploads
from services.container import Services

DASHBOARD_DIR = Path(__file__).parent / "dashboard"
log = structlog.get_logger("unimo.api")


class BodyLimit:
    """Refuse request bodies over `limit` bytes with 413, whether or not they announce their length: the body
    is read (up to the limit) before the app sees the request, so a chunked upload is measured too."""

    def __init__(self, app: ASGIApp, limit: int, streamed: dict[str, int] | None = None):
        # streamed: paths whose route reads the body as a stream and enforces its own (larger) limit, refused
        # here only when they announce more than that.
        self.app, self.limit, self.streamed = app, limit, streamed or {}

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        declared = dict(scope.get("headers") or []).get(b"content-length")
        limit = self.streamed.get(scope.get("path", ""), self.limit)
        if declared is not None and declared.isdigit() and int(declared) > limit:
            await self._too_large(send, limit)
            return
        if scope.get("path", "") in self.streamed:
            await self.app(scope, receive, send)
            return
        chunks, size = [], 0
        while True:
            message = await receive()
            if message["type"] != "http.request":  # the client went away
                await self.app(scope, _replay([message], receive), send)
                return
            size += len(message.get("body", b""))
            if size > self.limit:
                await self._too_large(send, self.limit)
                return
            chunks.append(message.get("body", b""))
            if not message.get("more_body", False):
                break
        body = {"type": "http.request", "body": b"".join(chunks), "more_body": False}
        await self.app(scope, _replay([body], receive), send)

    @staticmethod
    async def _too_large(send: Send, limit: int) -> None:
        body = f'{{"detail":"request body over {limit} bytes"}}'.encode()
        await send(
            {
                "type": "http.response.start",
                "status": 413,
                "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())],
            }
        )
        await send({"type": "http.response.body", "body": body})


def _replay(messages: list[Message], receive: Receive) -> Receive:
    """A receive() that gives these messages first, then whatever the client sends next (its disconnect)."""
    queue = list(messages)

    async def replayed() -> Message:
        return queue.pop(0) if queue else await receive()

    return replayed


async def unexpected_error(request: Request, exc: Exception) -> JSONResponse:
    """A 500 that says nothing about the request: the log line has the route and the exception's type only
    (an exception's message can quote the input, and a body can hold a secret)."""
    log.error("request_failed", method=request.method, path=request.url.path, error=type(exc).__name__)
    return JSONResponse({"detail": "internal error"}, status_code=500)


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
        docs_url=None,  # served below from the vendored Swagger UI: /docs works offline
        redoc_url=None,
        description="Control plane of the unimo data engine: submit prompt batches, follow every motion "
        "through generation, extraction and the gates, download artifacts and the dataset.",
    )
    app.state.services = services
    app.add_exception_handler(RequestValidationError, validation_error)  # type: ignore[arg-type]
    app.add_exception_handler(Exception, unexpected_error)
    routers = (batches.router, uploads.router, motions.router, artifacts.router, stats.router, dataset.router,
               health.router)  # fmt: skip
    for router in routers:
        app.include_router(router, prefix="/api/v1")
    app.mount("/static", StaticFiles(directory=DASHBOARD_DIR / "static"), name="static")

    @app.get("/", include_in_schema=False)
    def dashboard() -> FileResponse:
        return FileResponse(DASHBOARD_DIR / "index.html")

    @app.get("/docs", include_in_schema=False)
    def docs() -> HTMLResponse:
        vendor = "/static/vendor/swagger-ui"
        return get_swagger_ui_html(
            openapi_url=app.openapi_url or "/openapi.json", title="unimo API",
            swagger_js_url=f"{vendor}/swagger-ui-bundle.js", swagger_css_url=f"{vendor}/swagger-ui.css",
            swagger_favicon_url=f"{vendor}/favicon-32x32.png",
        )  # fmt: skip

    app.add_middleware(
        BodyLimit, limit=services.settings.max_request_bytes,
        streamed={f"/api/v1{uploads.PATH}": services.settings.max_upload_bytes},
    )  # fmt: skip
    return app
