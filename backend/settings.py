"""The service's settings: one pydantic-settings object (issue 4).

Sources, strongest first: keyword arguments (the CLI's flags), environment variables prefixed
``SHIELDCARE_`` (``SHIELDCARE_DATABASE_URL``, ``SHIELDCARE_BOARD`` …), the optional config file
named by ``SHIELDCARE_CONFIG`` (TOML, the same keys in lower case), then the defaults: simulator
board, 127.0.0.1:8000, data in the user's data folder (``$XDG_DATA_HOME/shieldcare``, else
``~/.local/share/shieldcare``), SQLite ``shieldcare.db`` in it.
"""

from __future__ import annotations

import math
import os
import tomllib
from pathlib import Path
from typing import Any, Literal

from pydantic import Field, field_validator, model_validator
from pydantic_settings import BaseSettings, PydanticBaseSettingsSource, SettingsConfigDict

ENV_PREFIX = "SHIELDCARE_"
CONFIG_ENV = "SHIELDCARE_CONFIG"


def default_data_dir() -> Path:
    """The user's data folder for ShieldCare (XDG base directory spec)."""
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "shieldcare"


class _TomlFile(PydanticBaseSettingsSource):
    """The config file named by SHIELDCARE_CONFIG, if any (a missing named file is an error)."""

    def __init__(self, settings_cls: type[BaseSettings]) -> None:
        super().__init__(settings_cls)
        name = os.environ.get(CONFIG_ENV, "").strip()
        self._data: dict[str, Any] = {}
        if name:
            path = Path(name).expanduser()
            try:
                self._data = tomllib.loads(path.read_text(encoding="utf-8"))
            except FileNotFoundError:
                raise ValueError(f"{CONFIG_ENV}={name}: no such file") from None
            except tomllib.TOMLDecodeError as exc:
                raise ValueError(f"{CONFIG_ENV}={name}: not valid TOML: {exc}") from None

    def get_field_value(self, field: Any, field_name: str) -> tuple[Any, str, bool]:
        return self._data.get(field_name), field_name, False

    def __call__(self) -> dict[str, Any]:
        return {k: v for k, v in self._data.items() if k in self.settings_cls.model_fields}


class Settings(BaseSettings):
    """Everything the service is configured with."""

    model_config = SettingsConfigDict(env_prefix=ENV_PREFIX, extra="forbid", frozen=True)

    board: Literal["sim", "serial"] = "sim"
    serial_port: str | None = None  #: device path; None: find the STM32 by its USB id
    host: str = "127.0.0.1"
    port: int = Field(8000, ge=1, le=65535)
    data_dir: Path = Field(default_factory=default_data_dir)
    #: any SQLAlchemy URL; empty: SQLite ``shieldcare.db`` in ``data_dir``
    database_url: str = ""
    #: the simulator's virtual patient (Table 2 id) and seed
    sim_patient: str = "person1"
    sim_seed: int = 0
    #: where the bed's hip-hatch state comes from: the API (PUT /bed/hatch) or the board's input
    hatch_source: Literal["api", "board"] = "api"
    loop_period_s: float = Field(0.005, gt=0.0005, le=0.05)
    #: how long a command waits for the loop to take it before the API answers 503 (s)
    command_timeout_s: float = Field(0.5, gt=0, le=10)
    #: the GIL switch interval (s): short, so the loop thread gets the CPU back in time
    switch_interval_s: float = Field(0.0005, gt=0, le=0.01)
    #: ask for a real-time priority for the control loop thread (needs CAP_SYS_NICE)
    loop_realtime: bool = True
    #: garbage collection: "auto" (the interpreter's, after a freeze at start) or "paced" (the
    #: loop runs it in its own slack; docs/PERFORMANCE.md compares them)
    loop_gc: Literal["auto", "paced"] = "auto"
    #: the nice value of the service's other threads (web, recorder), which share the
    #: interpreter lock with the loop: below ordinary programs so that one holding it is not
    #: preempted (priority.lift_threads; needs CAP_SYS_NICE or a nice rlimit; 0: leave them)
    service_nice: int = Field(-5, ge=-20, le=0)
    #: how much lower than that the web threads run (nice steps; 0: the same)
    web_nice: int = Field(0, ge=0, le=19)
    cors_origins: list[str] = Field(default_factory=list)  #: empty: CORS off
    session_ttl_s: int = Field(12 * 3600, ge=60)
    cookie_secure: bool = False  #: True behind HTTPS
    login_attempts: int = Field(5, ge=1)  #: failures per name and client per window
    login_window_s: float = Field(60.0, gt=0)
    #: each connection's TCP send buffer (bytes; 0: the kernel's autotuning, up to megabytes)
    socket_sndbuf_bytes: int = Field(128 * 1024, ge=0, le=16 * 1024 * 1024)
    max_body_bytes: int = Field(64 * 1024, ge=1024)
    frontend_dir: Path | None = None  #: the built UI; None: frontend/dist next to the package

    @classmethod
    def settings_customise_sources(
        cls,
        settings_cls: type[BaseSettings],
        init_settings: PydanticBaseSettingsSource,
        env_settings: PydanticBaseSettingsSource,
        dotenv_settings: PydanticBaseSettingsSource,
        file_secret_settings: PydanticBaseSettingsSource,
    ) -> tuple[PydanticBaseSettingsSource, ...]:
        return (init_settings, env_settings, _TomlFile(settings_cls))

    @field_validator("loop_period_s", "command_timeout_s", "switch_interval_s", "login_window_s")
    @classmethod
    def _finite(cls, v: float) -> float:
        if not math.isfinite(v):
            raise ValueError("must be a finite number")
        return v

    @model_validator(mode="after")
    def _serial_needs_nothing_else(self) -> Settings:
        if self.serial_port is not None and not self.serial_port.strip():
            raise ValueError("serial_port must not be empty (leave it unset to auto-detect)")
        return self

    @property
    def db_url(self) -> str:
        """The database URL in use."""
        return self.database_url or f"sqlite:///{self.data_dir / 'shieldcare.db'}"
