# ShieldCare on the simulator, its data (SQLite and files) in the named volume shieldcare-data.
#   docker compose up -d --build
# With the real shield's STM32 on a serial port, add the override (README, Docker):
#   docker compose -f docker-compose.yml -f docker-compose.serial.yml up -d
# First start: open http://localhost:8000/ and create the first admin, or from the shell:
#   docker compose exec shieldcare shieldcare user add NAME --role admin
# The control loop asks for a real-time priority (backend/service/priority.py): the rtprio and
# nice limits below let the non-root service user have it without any added capability.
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
    ulimits:
      rtprio: 20    # SCHED_FIFO up to priority 20 for the control loop thread
      nice: 30      # nice values down to -10: the service's other threads at -5 (service_nice),
                    # the loop at -10 where real-time is refused
    restart: unless-stopped

volumes:
  shieldcare-data:
