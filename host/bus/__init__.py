"""The buses the host speaks on (virtual, SocketCAN, UDP multicast), the recorder of runs and
logs, and the bring-up of the boards."""
