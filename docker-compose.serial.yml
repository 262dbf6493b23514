# Override: the real shield. Passes the STM32's USB serial device through to the container.
#   docker compose -f docker-compose.yml -f docker-compose.serial.yml up -d
# SHIELDCARE_SERIAL_DEVICE: the host's device (default /dev/ttyACM0; a /dev/serial/by-id/... name
#   survives re-plugging). It is always /dev/ttyACM0 inside the container.
# SHIELDCARE_SERIAL_GID: the group owning the device on the host (default dialout, right on
#   Debian/Ubuntu hosts); else its number: SHIELDCARE_SERIAL_GID=$(stat -c %g /dev/ttyACM0).
services:
  shieldcare:
    devices:
      - "${SHIELDCARE_SERIAL_DEVICE:-/dev/ttyACM0}:/dev/ttyACM0"
    group_add:
      - "${SHIELDCARE_SERIAL_GID:-dialout}"
    environment:
      SHIELDCARE_BOARD: serial
      SHIELDCARE_SERIAL_PORT: /dev/ttyACM0
