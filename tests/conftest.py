"""Shared pytest setup for the end-to-end tests."""


def pytest_configure(config):
    config.addinivalue_line(
        "markers",
        "vcan: end-to-end test on a real vcan0 (boots a VM through tools/with-vcan0 when the kernel has no CAN)",
    )
