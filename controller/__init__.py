"""The production singulation controller. Imports nothing from the rig (enforced)."""
