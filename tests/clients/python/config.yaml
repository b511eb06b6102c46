# openapi-python-client settings for tests/clients.rs: no formatter hooks
# (the generated code is only imported, never committed).
post_hooks: []
