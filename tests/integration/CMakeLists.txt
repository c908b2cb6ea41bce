# Multi-process tests (label: integration), each with its own DDS domain id.
add_test(NAME integration.paper_distributed
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/distributed_run.sh ${CMAKE_BINARY_DIR}/bin ${PROJECT_SOURCE_DIR} 31
          ${CMAKE_BINARY_DIR}/test-out/paper_distributed)
set_tests_properties(integration.paper_distributed PROPERTIES LABELS integration TIMEOUT 120)
