"""HTTP plumbing shared by every domain: dependencies, problem+json errors, pagination,
downloads."""
