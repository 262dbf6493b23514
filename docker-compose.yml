# ShieldCare on the simulator, its data (SQLite and files) in the named volume shieldcare-data.
#   docker compose up -d --build
# With the real shield's STM32 on a serial port, add the override (README, Docker):
#   docker compose -f docker-compose.yml -f docker-compose.serial.yml up -d
# Until `shieldcare serve` exists (issue 4) the image's command is `shieldcare compare`, which
# exits when done: run it once with `docker compose run --rm shieldcare` instead of `up`.
name: shieldcare

services:
  shieldcare:
    build:
      context: .
      dockerfile: Dockerfile
    image: shieldcare:latest
    ports:
      - "8000:8000"
    volumes:
      - shieldcare-data:/data
    environment:
      SHIELDCARE_BOARD: sim
      SHIELDCARE_DATA_DIR: /data
      SHIELDCARE_DATABASE_URL: sqlite:////data/shieldcare.db
    restart: unless-stopped

volumes:
  shieldcare-data:
