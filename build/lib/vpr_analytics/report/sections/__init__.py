"""Report sections: each module declares its entries (charts and tables) in display order."""
