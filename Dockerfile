# ShieldCare: the bedside service in one image. Build and run with docker compose (README, Docker).

# Stage 1: the caregiver UI, built to static files (npm packages come from the registry at
# build time only; the running image fetches nothing).
FROM node:20-slim AS ui
WORKDIR /ui
COPY frontend/package.json frontend/package-lock.json ./
RUN npm ci --no-audit --no-fund --loglevel=error
COPY frontend/ ./
RUN npm run build

# Stage 2: the service.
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
# The built UI (stage 1) goes beside them too; SHIELDCARE_FRONTEND_DIR points the service at it.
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
COPY --from=ui --chown=${UID}:${GID} /ui/dist/ frontend-dist/
ENV SHIELDCARE_FRONTEND_DIR=/home/shieldcare/frontend-dist
EXPOSE 8000

# The image has no curl: Python asks the service's own health endpoint (no sign-in needed).
HEALTHCHECK --interval=10s --timeout=3s --start-period=20s CMD ["python", "-c", \
  "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/api/v1/health', timeout=2)"]

# The service, listening on all the container's interfaces (compose publishes port 8000).
CMD ["shieldcare", "serve", "--host", "0.0.0.0", "--port", "8000"]
