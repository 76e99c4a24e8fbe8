# docker compose -f docker/compose.yaml up --build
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
volumes:
  territory-data:
