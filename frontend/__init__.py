"""StartLab's browser pages: templates and static files, served by backend.app."""
