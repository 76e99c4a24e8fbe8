# One server on its own SQLite file:
#   docker compose -f docker/compose.yaml up --build territory
# Three replicas on PostgreSQL behind a proxy (REST on port 8090, gRPC on 50061):
#   docker compose -f docker/compose.yaml --profile replicas up --build
#
# The replicas share the database and nothing else: each renews a lease there
# (TERRITORY_LEASE_MS), claims trainings and tournaments nobody runs, and answers a request
# for a match, batch or tournament another replica holds with that replica's advertised
# address; the proxy (docker/nginx.conf) follows those answers for REST clients. Kill one
# (`docker compose kill replica2`): after its lease its tournaments and trainings go on
# elsewhere and its open matches are marked interrupted.
services:
  territory:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    ports:
      - "8080:8080"
      - "50051:50051"
    environment:
      # TERRITORY_ADMIN_TOKEN: set one to require it for uploads and trainings
      TERRITORY_MAX_OPEN_MATCHES: "10000"
    volumes:
      - territory-data:/data
    restart: unless-stopped

  postgres:
    profiles: ["replicas"]
    image: postgres:16
    environment:
      POSTGRES_USER: territory
      POSTGRES_PASSWORD: territory
      POSTGRES_DB: territory
    volumes:
      - territory-pg:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U territory -d territory"]
      interval: 2s
      timeout: 3s
      retries: 30

  replica1: &replica
    profiles: ["replicas"]
    build:
      context: ..
      dockerfile: docker/Dockerfile
    depends_on:
      postgres:
        condition: service_healthy
    environment: &replica-env
      TERRITORY_DB: postgres://territory:territory@postgres:5432/territory
      TERRITORY_LEASE_MS: "10000"
      TERRITORY_ADVERTISE: replica1
    restart: unless-stopped

  replica2:
    <<: *replica
    environment:
      <<: *replica-env
      TERRITORY_ADVERTISE: replica2

  replica3:
    <<: *replica
    environment:
      <<: *replica-env
      TERRITORY_ADVERTISE: replica3

  proxy:
    profiles: ["replicas"]
    image: nginx:1.27
    depends_on: [replica1, replica2, replica3]
    ports:
      - "8090:8080"
      - "50061:50051"
    volumes:
      - ./nginx.conf:/etc/nginx/nginx.conf:ro

volumes:
  territory-data:
  territory-pg:
