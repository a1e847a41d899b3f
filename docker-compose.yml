# Scale-out deployment: PostgreSQL for metadata and the job queue, one API process (the only
# owner of the DuckDB file, ARCHITECTURE decision 2), N workers sharing the data volume:
#   docker compose up -d --scale worker=4
# No Docker engine runs on the development machines; this file is checked by reading it against
# backend/core/settings.py (every EGOCART_* variable below is a Settings field) and the CLI.
x-egocart-env: &egocart-env
  DATABASE_URL: postgresql://egocart:egocart@postgres:5432/egocart
  EGOCART_DATA_DIR: /data
  EGOCART_ENVIRONMENT: production
  EGOCART_SECRET_KEY: ${EGOCART_SECRET_KEY:?set EGOCART_SECRET_KEY to a long random string}
  EGOCART_SAMPLE_FPS: "3"
  EGOCART_UPLOAD_MAX_BYTES: "4294967296"
  EGOCART_WORKER_CONCURRENCY: "1"
  EGOCART_KEEP_RAW_VIDEOS_DAYS: "0"

services:
  postgres:
    image: postgres:15
    environment:
      POSTGRES_USER: egocart
      POSTGRES_PASSWORD: egocart
      POSTGRES_DB: egocart
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U egocart -d egocart"]
      interval: 5s
      timeout: 3s
      retries: 20

  api:
    build: .
    image: egocart:latest
    command: ["egocart", "serve", "--host", "0.0.0.0", "--port", "8000"]
    environment:
      <<: *egocart-env
    volumes:
      - data:/data
    ports:
      - "8000:8000"
    depends_on:
      postgres:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/api/health', timeout=3)"]
      interval: 10s
      timeout: 5s
      retries: 12
      start_period: 20s
    restart: unless-stopped

  worker:
    image: egocart:latest
    command: ["egocart", "worker"]
    environment:
      <<: *egocart-env
    volumes:
      - data:/data
    depends_on:
      api:
        condition: service_healthy   # the API runs the migrations at start-up
    healthcheck:
      test: ["CMD", "python", "-c", "import sqlalchemy, backend.core.settings as s; sqlalchemy.create_engine(s.get_settings().sqlalchemy_url).connect().close()"]
      interval: 30s
      timeout: 10s
      retries: 3
    restart: unless-stopped

volumes:
  data:
  pgdata:
