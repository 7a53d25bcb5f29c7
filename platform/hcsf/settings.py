"""Settings from the environment (HCSF_*), in one pydantic-settings class."""

from __future__ import annotations

import os
from pathlib import Path

from pydantic_settings import BaseSettings, SettingsConfigDict


def default_data_dir() -> Path:
    """$XDG_DATA_HOME/hcsf-study, else ~/.local/share/hcsf-study."""
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "hcsf-study"


class Settings(BaseSettings):
    """Where the study database lives and which protocol is used.

    HCSF_DATABASE_URL overrides the SQLite default at HCSF_DATA_DIR/study.sqlite.
    """

    model_config = SettingsConfigDict(env_prefix="HCSF_", extra="ignore")

    database_url: str | None = None
    data_dir: Path = default_data_dir()
    protocol_dir: Path | None = None
    operator: str = os.environ.get("USER", "experimenter") or "experimenter"

    @property
    def url(self) -> str:
        if self.database_url:
            return self.database_url
        return f"sqlite:///{self.data_dir / 'study.sqlite'}"
