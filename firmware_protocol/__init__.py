"""The wire format shared by the station and the ESP32 firmware (standard library only)."""
