"""Runtime settings from CONTOUR_TEACH_* environment variables (built in the app factory's lifespan)."""

from pathlib import Path

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    """Every knob of the web app in one place; override with CONTOUR_TEACH_<NAME>."""

    model_config = SettingsConfigDict(env_prefix="CONTOUR_TEACH_", extra="ignore")

    data_dir: Path = Path("./data")
    host: str = "127.0.0.1"
    port: int = Field(8000, ge=0, le=65535)
    # Cap on sessions that hold a worker (created, running or paused); past it POST /api/sessions → 429.
    max_sessions: int = Field(4, ge=1, le=64)
    # Finished sessions kept in memory (each holds a MuJoCo model); older ones are forgotten (404).
    keep_finished_sessions: int = Field(50, ge=1, le=10_000)
    # Loopback port of the embedded viser server; 0 lets the OS pick a free one.
    viser_port: int = Field(0, ge=0, le=65535)
    # Rate of pose updates pushed to the viewer while a session runs [Hz].
    viewer_hz: float = Field(30.0, gt=0, le=120)
    # Uploaded meshes (POST /api/workpieces): body cap [MB = 10^6 bytes] → 413, and face cap → 422.
    max_upload_mb: float = Field(50.0, gt=0, le=2000)
    max_faces: int = Field(500_000, ge=100, le=5_000_000)
    # Uploaded parts kept in memory between uses, by their faces together (~400 B per face resident);
    # others are read from disk when a session or a view needs them (~1 s for 400k faces).
    part_cache_faces: int = Field(1_000_000, ge=0, le=50_000_000)
    database_url: str | None = None  # CONTOUR_TEACH_DATABASE_URL; unset = sqlite:///<data_dir>/contour-teach.db
