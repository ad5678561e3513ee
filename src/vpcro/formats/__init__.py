"""The files a network comes from and goes to: GeoJSON networks, OpenStreetMap extracts, and
traffic data (observed speeds or classes, SUMO edge data) applied to a network document."""
