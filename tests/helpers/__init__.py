"""Test data and builders shared by several test modules (not tests: pytest collects nothing
here). Import as ``tests.helpers.NAME``; test modules never import each other."""
