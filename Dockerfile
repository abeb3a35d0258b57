# One image for every LabFleet process (server, agent, simulator); the command picks it.
FROM node:20-bookworm-slim AS frontend
WORKDIR /src/frontend
COPY frontend/package.json frontend/package-lock.json ./
RUN npm ci --no-audit --no-fund
COPY frontend/ ./
RUN npm run build

FROM python:3.11-slim-bookworm
WORKDIR /app
RUN apt-get update && apt-get install -y --no-install-recommends libgl1 libglib2.0-0 \
    && rm -rf /var/lib/apt/lists/*
COPY pyproject.toml README.md alembic.ini ./
COPY backend/ backend/
COPY robot_agent/ robot_agent/
COPY maps/ maps/
COPY labfleet_cli/ labfleet_cli/
COPY migrations/ migrations/
RUN pip install --no-cache-dir '.[server]'
COPY --from=frontend /src/frontend/dist frontend/dist
ENV LABFLEET_DATABASE_URL=sqlite:////data/labfleet.db \
    LABFLEET_DATA_DIR=/data \
    LABFLEET_FRONTEND_DIR=/app/frontend/dist
VOLUME /data
EXPOSE 8000 8080
CMD ["labfleet", "serve", "--host", "0.0.0.0", "--port", "8000"]
