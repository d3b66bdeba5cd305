"""Meshcat listens on the loopback interface, and moves on from a taken port."""

import socket
from pathlib import Path

import pytest

from diagrams.playback import start_meshcat


def listening_addresses(port: int) -> list[str]:
    """Local IPv4 addresses with a socket listening on `port` (from /proc)."""
    addresses = []
    for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        local, state = line.split()[1], line.split()[3]
        address, local_port = local.split(":")
        if int(local_port, 16) == port and state == "0A":  # TCP_LISTEN
            octets = bytes.fromhex(address)[::-1]
            addresses.append(".".join(str(b) for b in octets))
    return addresses


@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="needs Linux /proc")
def test_meshcat_binds_to_loopback_only():
    dut = start_meshcat()
    addresses = listening_addresses(dut.port())
    assert addresses and all(a.startswith("127.") for a in addresses), addresses
    assert "localhost" in dut.web_url() or "127.0.0.1" in dut.web_url()


def test_taken_port_is_reported_and_the_next_one_used():
    blocker = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    blocker.bind(("127.0.0.1", 0))
    blocker.listen()
    taken = blocker.getsockname()[1]
    messages = []
    try:
        dut = start_meshcat(port=taken, notify=messages.append)
        assert dut.port() > taken
        assert messages == [f"Meshcat port {taken} is taken; using port {dut.port()}"]
    finally:
        blocker.close()
