# ShieldCare: the bedside service in one image. Build and run with docker compose (README, Docker).
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_ROOT_USER_ACTION=ignore \
    MPLBACKEND=Agg

# The service's user: not root. Give UID/GID of a host user to share a bind-mounted data dir.
ARG UID=1000
ARG GID=1000
RUN groupadd --system --gid "${GID}" shieldcare \
 && useradd --system --uid "${UID}" --gid shieldcare --create-home --home-dir /home/shieldcare \
      --shell /usr/sbin/nologin shieldcare \
 && mkdir -p /data \
 && chown shieldcare:shieldcare /data

# The package, installed as a user gets it (not editable); the sources are not kept.
# The Alembic scripts go beside it, in the service's working directory, where
# backend/storage/db.py looks for ./migrations when the package has none next to it.
# (When frontend/ exists, its built UI must reach the image too.)
WORKDIR /tmp/src
COPY pyproject.toml README.md ./
COPY backend/ backend/
COPY device/ device/
RUN pip install '.[postgresql]' \
 && rm -rf /tmp/src

# A new named volume starts as a copy of this directory, so it is the service user's.
VOLUME ["/data"]
ENV SHIELDCARE_DATA_DIR=/data

USER ${UID}:${GID}
WORKDIR /home/shieldcare
COPY --chown=${UID}:${GID} alembic.ini ./
COPY --chown=${UID}:${GID} migrations/ migrations/
EXPOSE 8000

# The image has no curl: Python asks the service's own health endpoint (no sign-in needed).
HEALTHCHECK --interval=10s --timeout=3s --start-period=20s CMD ["python", "-c", \
  "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/api/v1/health', timeout=2)"]

# The service, listening on all the container's interfaces (compose publishes port 8000).
CMD ["shieldcare", "serve", "--host", "0.0.0.0", "--port", "8000"]
