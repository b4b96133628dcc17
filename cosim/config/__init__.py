"""The files a user writes, read and checked: faults, scenarios, cases and sweep specs."""
