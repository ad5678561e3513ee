"""The routing core: network arrays, traffic classes, vehicles and prices, costs, search (trees),
endpoints and queries, route results, pricing and comparison, and the batch loop. It imports nothing above
the base modules; ``vpcro`` re-exports its public API."""
