"""MAVLink 2 over CAN (docs/can.md): framing, a socketcand bus simulator, and a pymavlink connection."""
