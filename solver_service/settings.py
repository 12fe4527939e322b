"""Service settings (pydantic-settings): read from ``HERMITE_HEART_*`` environment variables.

Settings are a value handed to :func:`solver_service.main.create_app`, never a module global
(house-style.md §4.4 habit 6). The one safety rule checked here: binding any address other
than loopback requires an API token (issue 5, "Safety").
"""

from __future__ import annotations

import ipaddress
from pathlib import Path
from typing import Any

from pydantic import Field, SecretStr, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from solver_service.limits import DEFAULT_LIMITS, Limits

LOOPBACK_NAMES = {"localhost", "localhost.localdomain", "ip6-localhost"}


def is_loopback(host: str) -> bool:
    """True for 127.0.0.0/8, ::1 and the usual loopback host names.

    >>> is_loopback("127.0.0.1"), is_loopback("0.0.0.0"), is_loopback("::1")
    (True, False, True)
    """
    if host.lower() in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


class Settings(BaseSettings):
    """Everything the service can be told; each field is also ``HERMITE_HEART_<NAME>``."""

    model_config = SettingsConfigDict(env_prefix="HERMITE_HEART_", extra="ignore")

    host: str = "127.0.0.1"
    port: int = Field(default=8000, ge=0, le=65535)
    data_dir: Path = Path("hermite-heart-data")
    workers: int = Field(default=2, ge=1, le=256, description="local solver processes")
    dask_scheduler: str | None = Field(default=None, description="tcp://HOST:PORT of a Dask scheduler")
    token: SecretStr | None = Field(default=None, description="bearer token; required off loopback")
    max_body_bytes: int = Field(default=64 * 1024 * 1024, ge=1024, description="request body limit (bytes)")
    max_header_bytes: int = Field(
        default=64 * 1024,
        ge=4096,
        description="request header block limit (bytes); larger is refused by the server (400) or 431",
    )
    max_headers: int = Field(default=100, ge=8, description="request header fields beyond which 431")
    min_free_bytes: int = Field(
        default=64 * 1024 * 1024,
        ge=0,
        description="free space the data directory must keep: below it submissions get 507 and a "
        "running job's checkpoint is not written (the job fails, keeping its converged steps)",
    )
    decoder_workers: int = Field(
        default=1, ge=1, le=64, description="processes that decode request bodies over inline_decode_bytes"
    )
    inline_decode_bytes: int = Field(
        default=1024 * 1024,
        ge=0,
        description="bodies up to this size decode in a thread; larger ones in a decoder process",
    )
    api_threads: int = Field(
        default=4,
        ge=1,
        le=256,
        description="threads that run the API's short blocking work (database reads, small "
        "decodes); more only contend for the GIL with the event loop",
    )
    decoder_nice: int = Field(
        default=10, ge=0, le=19, description="niceness of the body-decoding processes (hostile bodies)"
    )
    max_sweep_jobs: int = Field(default=256, ge=1, description="largest parameter grid accepted")
    max_queued: int = Field(default=1000, ge=1, description="queued jobs beyond which submissions get 429")
    reuse_results: bool = Field(default=True, description="identical requests reuse a finished result")
    checkpoint_s: float | None = Field(
        default=30.0,
        gt=0,
        description="local jobs save a resumable checkpoint "
        "about this often (s); none: restart from scratch after a crash",
    )
    worker_nice: int = Field(
        default=10, ge=0, le=19, description="niceness of local solver processes (batch work)"
    )
    event_poll_s: float = Field(default=0.2, gt=0, description="SSE refresh interval (s)")
    heartbeat_s: float = Field(default=15.0, gt=0, description="SSE keep-alive comment interval (s)")
    limits: dict[str, int] = Field(
        default_factory=dict,
        description="raise or lower document limits (solver_service/limits.py), e.g. "
        'HERMITE_HEART_LIMITS=\'{"max_elements": 200000, "max_cost": 2000000000}\'',
    )
    max_job_s: float | None = Field(
        default=86400.0,
        gt=0,
        description="a running job is stopped (failed: time limit) after this many seconds; none: no limit",
    )
    validator_workers: int = Field(
        default=2, ge=1, le=64, description="processes that validate submissions in parallel"
    )
    validator_fast_lane_elements: int = Field(
        default=500,
        ge=0,
        description="one more validator only for requests of at most this many elements (0: none)",
    )
    validation_timeout_s: float = Field(
        default=30.0, gt=0, description="a validation taking longer is stopped and refused (422)"
    )

    @field_validator("limits", mode="before")
    @classmethod
    def _known_limits(cls, value: Any) -> Any:
        if isinstance(value, dict):
            DEFAULT_LIMITS.with_overrides(value)  # unknown names, non-positive values: refused
        return value

    @model_validator(mode="after")
    def _token_off_loopback(self) -> Settings:
        if not is_loopback(self.host) and (self.token is None or not self.token.get_secret_value()):
            raise ValueError(
                f"binding {self.host!r} (not loopback) requires an API token (--token or HERMITE_HEART_TOKEN)"
            )
        if self.token is not None:
            secret = self.token.get_secret_value()
            if len(secret.strip()) < 16:
                raise ValueError("the API token must be at least 16 characters, not counting spaces")
            if any(c.isspace() for c in secret) or not secret.isprintable():
                # A header value cannot carry it reliably (RFC 7230 field values; RFC 6750 b64token).
                raise ValueError("the API token must not contain spaces or control characters")
        return self

    @property
    def limits_value(self) -> Limits:
        """The document limits in force: the defaults with :attr:`limits` applied."""
        return DEFAULT_LIMITS.with_overrides(self.limits)

    @property
    def token_value(self) -> str | None:
        return None if self.token is None else self.token.get_secret_value()
