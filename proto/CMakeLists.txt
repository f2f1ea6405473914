# Protobuf schemas: what the daemon publishes (messages.proto), its control endpoint (control.proto) and the recording format (recording.proto).
set(STEREOISP_PROTOS
  ${CMAKE_CURRENT_SOURCE_DIR}/stereoisp/v1/common.proto
  ${CMAKE_CURRENT_SOURCE_DIR}/stereoisp/v1/control.proto
  ${CMAKE_CURRENT_SOURCE_DIR}/stereoisp/v1/messages.proto
  ${CMAKE_CURRENT_SOURCE_DIR}/stereoisp/v1/recording.proto)

set(GEN_DIR ${CMAKE_CURRENT_BINARY_DIR}/gen)
set(PY_DIR ${CMAKE_BINARY_DIR}/python)
file(MAKE_DIRECTORY ${GEN_DIR} ${PY_DIR})
set(GEN_SRCS)
set(GEN_PY)
foreach(proto ${STEREOISP_PROTOS})
  get_filename_component(stem ${proto} NAME_WE)
  list(APPEND GEN_SRCS ${GEN_DIR}/stereoisp/v1/${stem}.pb.cc)
  list(APPEND GEN_HDRS ${GEN_DIR}/stereoisp/v1/${stem}.pb.h)
  list(APPEND GEN_PY ${PY_DIR}/stereoisp/v1/${stem}_pb2.py)
endforeach()

add_custom_command(
  OUTPUT ${GEN_SRCS} ${GEN_HDRS} ${GEN_PY}
  COMMAND protobuf::protoc --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
          --cpp_out=${GEN_DIR} --python_out=${PY_DIR} ${STEREOISP_PROTOS}
  DEPENDS ${STEREOISP_PROTOS}
  COMMENT "Generating C++ and Python code from the stereoisp.v1 schemas")

add_library(stereoisp_proto STATIC ${GEN_SRCS} image_message.cpp)
target_include_directories(stereoisp_proto PUBLIC $<BUILD_INTERFACE:${GEN_DIR}> $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/stereoisp>)
target_link_libraries(stereoisp_proto PUBLIC protobuf::libprotobuf opencv_core)
set_target_properties(stereoisp_proto PROPERTIES POSITION_INDEPENDENT_CODE ON)
