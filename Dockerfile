# One image for the API and the workers (docker-compose.yml runs it both ways).
# No Docker engine runs on the development machines: this file is kept correct by reading it
# against the Makefile (the same steps: torch first, then the project, then the frontend).

FROM python:3.11-slim AS python-base
ENV PIP_DISABLE_PIP_VERSION_CHECK=1 PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1
WORKDIR /app
# torch first, pinned, so nothing later pulls another build. Point PIP_EXTRA_INDEX_URL at a
# CPU-only wheel index at build time to keep the image small.
ARG PIP_EXTRA_INDEX_URL=""
RUN pip install --no-cache-dir torch==2.13.0
COPY pyproject.toml README.md alembic.ini ./
COPY backend backend
COPY worker worker
COPY migrations migrations
RUN pip install --no-cache-dir .

FROM python-base AS openapi
RUN python -m backend.openapi /openapi.json

FROM node:20-slim AS frontend
WORKDIR /frontend
COPY frontend/package.json frontend/package-lock.json ./
RUN npm ci --no-audit --no-fund
COPY frontend/ ./
COPY --from=openapi /openapi.json ./openapi.json
RUN npm run build

FROM python-base
COPY --from=frontend /frontend/dist /app/frontend/dist
ENV EGOCART_DATA_DIR=/data EGOCART_HOST=0.0.0.0 EGOCART_PORT=8000
VOLUME ["/data"]
EXPOSE 8000
CMD ["egocart", "serve"]
